<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-17T08:29:03.817138+00:00 by Eclipse SUMO netconvert 1.28.0
<netconvertConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netconvertConfiguration.xsd">

    <input>
        <node-files value="roads.nod.xml"/>
        <edge-files value="roads.edg.xml"/>
    </input>

    <output>
        <output-file value="roads.net.xml"/>
    </output>

    <junctions>
        <no-turnarounds value="true"/>
    </junctions>

    <report>
        <xml-validation value="never"/>
        <no-warnings value="true"/>
    </report>

</netconvertConfiguration>
-->

<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.50" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="0.00,1280.00" convBoundary="0.00,0.00,3000.00,1260.00" origBoundary="0.00,-1280.00,3000.00,-20.00" projParameter="!"/>

    <edge id="road0" from="start0" to="end0" priority="1">
        <lane id="road0_0" index="0" speed="50.00" length="3000.00" shape="0.00,1258.40 3000.00,1258.40"/>
    </edge>
    <edge id="road1" from="start1" to="end1" priority="1">
        <lane id="road1_0" index="0" speed="50.00" length="3000.00" shape="0.00,1238.40 3000.00,1238.40"/>
    </edge>
    <edge id="road10" from="start10" to="end10" priority="1">
        <lane id="road10_0" index="0" speed="50.00" length="3000.00" shape="0.00,1058.40 3000.00,1058.40"/>
    </edge>
    <edge id="road11" from="start11" to="end11" priority="1">
        <lane id="road11_0" index="0" speed="50.00" length="3000.00" shape="0.00,1038.40 3000.00,1038.40"/>
    </edge>
    <edge id="road12" from="start12" to="end12" priority="1">
        <lane id="road12_0" index="0" speed="50.00" length="3000.00" shape="0.00,1018.40 3000.00,1018.40"/>
    </edge>
    <edge id="road13" from="start13" to="end13" priority="1">
        <lane id="road13_0" index="0" speed="50.00" length="3000.00" shape="0.00,998.40 3000.00,998.40"/>
    </edge>
    <edge id="road14" from="start14" to="end14" priority="1">
        <lane id="road14_0" index="0" speed="50.00" length="3000.00" shape="0.00,978.40 3000.00,978.40"/>
    </edge>
    <edge id="road15" from="start15" to="end15" priority="1">
        <lane id="road15_0" index="0" speed="50.00" length="3000.00" shape="0.00,958.40 3000.00,958.40"/>
    </edge>
    <edge id="road16" from="start16" to="end16" priority="1">
        <lane id="road16_0" index="0" speed="50.00" length="3000.00" shape="0.00,938.40 3000.00,938.40"/>
    </edge>
    <edge id="road17" from="start17" to="end17" priority="1">
        <lane id="road17_0" index="0" speed="50.00" length="3000.00" shape="0.00,918.40 3000.00,918.40"/>
    </edge>
    <edge id="road18" from="start18" to="end18" priority="1">
        <lane id="road18_0" index="0" speed="50.00" length="3000.00" shape="0.00,898.40 3000.00,898.40"/>
    </edge>
    <edge id="road19" from="start19" to="end19" priority="1">
        <lane id="road19_0" index="0" speed="50.00" length="3000.00" shape="0.00,878.40 3000.00,878.40"/>
    </edge>
    <edge id="road2" from="start2" to="end2" priority="1">
        <lane id="road2_0" index="0" speed="50.00" length="3000.00" shape="0.00,1218.40 3000.00,1218.40"/>
    </edge>
    <edge id="road20" from="start20" to="end20" priority="1">
        <lane id="road20_0" index="0" speed="50.00" length="3000.00" shape="0.00,858.40 3000.00,858.40"/>
    </edge>
    <edge id="road21" from="start21" to="end21" priority="1">
        <lane id="road21_0" index="0" speed="50.00" length="3000.00" shape="0.00,838.40 3000.00,838.40"/>
    </edge>
    <edge id="road22" from="start22" to="end22" priority="1">
        <lane id="road22_0" index="0" speed="50.00" length="3000.00" shape="0.00,818.40 3000.00,818.40"/>
    </edge>
    <edge id="road23" from="start23" to="end23" priority="1">
        <lane id="road23_0" index="0" speed="50.00" length="3000.00" shape="0.00,798.40 3000.00,798.40"/>
    </edge>
    <edge id="road24" from="start24" to="end24" priority="1">
        <lane id="road24_0" index="0" speed="50.00" length="3000.00" shape="0.00,778.40 3000.00,778.40"/>
    </edge>
    <edge id="road25" from="start25" to="end25" priority="1">
        <lane id="road25_0" index="0" speed="50.00" length="3000.00" shape="0.00,758.40 3000.00,758.40"/>
    </edge>
    <edge id="road26" from="start26" to="end26" priority="1">
        <lane id="road26_0" index="0" speed="50.00" length="3000.00" shape="0.00,738.40 3000.00,738.40"/>
    </edge>
    <edge id="road27" from="start27" to="end27" priority="1">
        <lane id="road27_0" index="0" speed="50.00" length="3000.00" shape="0.00,718.40 3000.00,718.40"/>
    </edge>
    <edge id="road28" from="start28" to="end28" priority="1">
        <lane id="road28_0" index="0" speed="50.00" length="3000.00" shape="0.00,698.40 3000.00,698.40"/>
    </edge>
    <edge id="road29" from="start29" to="end29" priority="1">
        <lane id="road29_0" index="0" speed="50.00" length="3000.00" shape="0.00,678.40 3000.00,678.40"/>
    </edge>
    <edge id="road3" from="start3" to="end3" priority="1">
        <lane id="road3_0" index="0" speed="50.00" length="3000.00" shape="0.00,1198.40 3000.00,1198.40"/>
    </edge>
    <edge id="road30" from="start30" to="end30" priority="1">
        <lane id="road30_0" index="0" speed="50.00" length="3000.00" shape="0.00,658.40 3000.00,658.40"/>
    </edge>
    <edge id="road31" from="start31" to="end31" priority="1">
        <lane id="road31_0" index="0" speed="50.00" length="3000.00" shape="0.00,638.40 3000.00,638.40"/>
    </edge>
    <edge id="road32" from="start32" to="end32" priority="1">
        <lane id="road32_0" index="0" speed="50.00" length="3000.00" shape="0.00,618.40 3000.00,618.40"/>
    </edge>
    <edge id="road33" from="start33" to="end33" priority="1">
        <lane id="road33_0" index="0" speed="50.00" length="3000.00" shape="0.00,598.40 3000.00,598.40"/>
    </edge>
    <edge id="road34" from="start34" to="end34" priority="1">
        <lane id="road34_0" index="0" speed="50.00" length="3000.00" shape="0.00,578.40 3000.00,578.40"/>
    </edge>
    <edge id="road35" from="start35" to="end35" priority="1">
        <lane id="road35_0" index="0" speed="50.00" length="3000.00" shape="0.00,558.40 3000.00,558.40"/>
    </edge>
    <edge id="road36" from="start36" to="end36" priority="1">
        <lane id="road36_0" index="0" speed="50.00" length="3000.00" shape="0.00,538.40 3000.00,538.40"/>
    </edge>
    <edge id="road37" from="start37" to="end37" priority="1">
        <lane id="road37_0" index="0" speed="50.00" length="3000.00" shape="0.00,518.40 3000.00,518.40"/>
    </edge>
    <edge id="road38" from="start38" to="end38" priority="1">
        <lane id="road38_0" index="0" speed="50.00" length="3000.00" shape="0.00,498.40 3000.00,498.40"/>
    </edge>
    <edge id="road39" from="start39" to="end39" priority="1">
        <lane id="road39_0" index="0" speed="50.00" length="3000.00" shape="0.00,478.40 3000.00,478.40"/>
    </edge>
    <edge id="road4" from="start4" to="end4" priority="1">
        <lane id="road4_0" index="0" speed="50.00" length="3000.00" shape="0.00,1178.40 3000.00,1178.40"/>
    </edge>
    <edge id="road40" from="start40" to="end40" priority="1">
        <lane id="road40_0" index="0" speed="50.00" length="3000.00" shape="0.00,458.40 3000.00,458.40"/>
    </edge>
    <edge id="road41" from="start41" to="end41" priority="1">
        <lane id="road41_0" index="0" speed="50.00" length="3000.00" shape="0.00,438.40 3000.00,438.40"/>
    </edge>
    <edge id="road42" from="start42" to="end42" priority="1">
        <lane id="road42_0" index="0" speed="50.00" length="3000.00" shape="0.00,418.40 3000.00,418.40"/>
    </edge>
    <edge id="road43" from="start43" to="end43" priority="1">
        <lane id="road43_0" index="0" speed="50.00" length="3000.00" shape="0.00,398.40 3000.00,398.40"/>
    </edge>
    <edge id="road44" from="start44" to="end44" priority="1">
        <lane id="road44_0" index="0" speed="50.00" length="3000.00" shape="0.00,378.40 3000.00,378.40"/>
    </edge>
    <edge id="road45" from="start45" to="end45" priority="1">
        <lane id="road45_0" index="0" speed="50.00" length="3000.00" shape="0.00,358.40 3000.00,358.40"/>
    </edge>
    <edge id="road46" from="start46" to="end46" priority="1">
        <lane id="road46_0" index="0" speed="50.00" length="3000.00" shape="0.00,338.40 3000.00,338.40"/>
    </edge>
    <edge id="road47" from="start47" to="end47" priority="1">
        <lane id="road47_0" index="0" speed="50.00" length="3000.00" shape="0.00,318.40 3000.00,318.40"/>
    </edge>
    <edge id="road48" from="start48" to="end48" priority="1">
        <lane id="road48_0" index="0" speed="50.00" length="3000.00" shape="0.00,298.40 3000.00,298.40"/>
    </edge>
    <edge id="road49" from="start49" to="end49" priority="1">
        <lane id="road49_0" index="0" speed="50.00" length="3000.00" shape="0.00,278.40 3000.00,278.40"/>
    </edge>
    <edge id="road5" from="start5" to="end5" priority="1">
        <lane id="road5_0" index="0" speed="50.00" length="3000.00" shape="0.00,1158.40 3000.00,1158.40"/>
    </edge>
    <edge id="road50" from="start50" to="end50" priority="1">
        <lane id="road50_0" index="0" speed="50.00" length="3000.00" shape="0.00,258.40 3000.00,258.40"/>
    </edge>
    <edge id="road51" from="start51" to="end51" priority="1">
        <lane id="road51_0" index="0" speed="50.00" length="3000.00" shape="0.00,238.40 3000.00,238.40"/>
    </edge>
    <edge id="road52" from="start52" to="end52" priority="1">
        <lane id="road52_0" index="0" speed="50.00" length="3000.00" shape="0.00,218.40 3000.00,218.40"/>
    </edge>
    <edge id="road53" from="start53" to="end53" priority="1">
        <lane id="road53_0" index="0" speed="50.00" length="3000.00" shape="0.00,198.40 3000.00,198.40"/>
    </edge>
    <edge id="road54" from="start54" to="end54" priority="1">
        <lane id="road54_0" index="0" speed="50.00" length="3000.00" shape="0.00,178.40 3000.00,178.40"/>
    </edge>
    <edge id="road55" from="start55" to="end55" priority="1">
        <lane id="road55_0" index="0" speed="50.00" length="3000.00" shape="0.00,158.40 3000.00,158.40"/>
    </edge>
    <edge id="road56" from="start56" to="end56" priority="1">
        <lane id="road56_0" index="0" speed="50.00" length="3000.00" shape="0.00,138.40 3000.00,138.40"/>
    </edge>
    <edge id="road57" from="start57" to="end57" priority="1">
        <lane id="road57_0" index="0" speed="50.00" length="3000.00" shape="0.00,118.40 3000.00,118.40"/>
    </edge>
    <edge id="road58" from="start58" to="end58" priority="1">
        <lane id="road58_0" index="0" speed="50.00" length="3000.00" shape="0.00,98.40 3000.00,98.40"/>
    </edge>
    <edge id="road59" from="start59" to="end59" priority="1">
        <lane id="road59_0" index="0" speed="50.00" length="3000.00" shape="0.00,78.40 3000.00,78.40"/>
    </edge>
    <edge id="road6" from="start6" to="end6" priority="1">
        <lane id="road6_0" index="0" speed="50.00" length="3000.00" shape="0.00,1138.40 3000.00,1138.40"/>
    </edge>
    <edge id="road60" from="start60" to="end60" priority="1">
        <lane id="road60_0" index="0" speed="50.00" length="3000.00" shape="0.00,58.40 3000.00,58.40"/>
    </edge>
    <edge id="road61" from="start61" to="end61" priority="1">
        <lane id="road61_0" index="0" speed="50.00" length="3000.00" shape="0.00,38.40 3000.00,38.40"/>
    </edge>
    <edge id="road62" from="start62" to="end62" priority="1">
        <lane id="road62_0" index="0" speed="50.00" length="3000.00" shape="0.00,18.40 3000.00,18.40"/>
    </edge>
    <edge id="road63" from="start63" to="end63" priority="1">
        <lane id="road63_0" index="0" speed="50.00" length="3000.00" shape="0.00,-1.60 3000.00,-1.60"/>
    </edge>
    <edge id="road7" from="start7" to="end7" priority="1">
        <lane id="road7_0" index="0" speed="50.00" length="3000.00" shape="0.00,1118.40 3000.00,1118.40"/>
    </edge>
    <edge id="road8" from="start8" to="end8" priority="1">
        <lane id="road8_0" index="0" speed="50.00" length="3000.00" shape="0.00,1098.40 3000.00,1098.40"/>
    </edge>
    <edge id="road9" from="start9" to="end9" priority="1">
        <lane id="road9_0" index="0" speed="50.00" length="3000.00" shape="0.00,1078.40 3000.00,1078.40"/>
    </edge>

    <junction id="end0" type="dead_end" x="3000.00" y="1260.00" incLanes="road0_0" intLanes="" shape="3000.00,1256.80 3000.00,1260.00"/>
    <junction id="end1" type="dead_end" x="3000.00" y="1240.00" incLanes="road1_0" intLanes="" shape="3000.00,1236.80 3000.00,1240.00"/>
    <junction id="end10" type="dead_end" x="3000.00" y="1060.00" incLanes="road10_0" intLanes="" shape="3000.00,1056.80 3000.00,1060.00"/>
    <junction id="end11" type="dead_end" x="3000.00" y="1040.00" incLanes="road11_0" intLanes="" shape="3000.00,1036.80 3000.00,1040.00"/>
    <junction id="end12" type="dead_end" x="3000.00" y="1020.00" incLanes="road12_0" intLanes="" shape="3000.00,1016.80 3000.00,1020.00"/>
    <junction id="end13" type="dead_end" x="3000.00" y="1000.00" incLanes="road13_0" intLanes="" shape="3000.00,996.80 3000.00,1000.00"/>
    <junction id="end14" type="dead_end" x="3000.00" y="980.00" incLanes="road14_0" intLanes="" shape="3000.00,976.80 3000.00,980.00"/>
    <junction id="end15" type="dead_end" x="3000.00" y="960.00" incLanes="road15_0" intLanes="" shape="3000.00,956.80 3000.00,960.00"/>
    <junction id="end16" type="dead_end" x="3000.00" y="940.00" incLanes="road16_0" intLanes="" shape="3000.00,936.80 3000.00,940.00"/>
    <junction id="end17" type="dead_end" x="3000.00" y="920.00" incLanes="road17_0" intLanes="" shape="3000.00,916.80 3000.00,920.00"/>
    <junction id="end18" type="dead_end" x="3000.00" y="900.00" incLanes="road18_0" intLanes="" shape="3000.00,896.80 3000.00,900.00"/>
    <junction id="end19" type="dead_end" x="3000.00" y="880.00" incLanes="road19_0" intLanes="" shape="3000.00,876.80 3000.00,880.00"/>
    <junction id="end2" type="dead_end" x="3000.00" y="1220.00" incLanes="road2_0" intLanes="" shape="3000.00,1216.80 3000.00,1220.00"/>
    <junction id="end20" type="dead_end" x="3000.00" y="860.00" incLanes="road20_0" intLanes="" shape="3000.00,856.80 3000.00,860.00"/>
    <junction id="end21" type="dead_end" x="3000.00" y="840.00" incLanes="road21_0" intLanes="" shape="3000.00,836.80 3000.00,840.00"/>
    <junction id="end22" type="dead_end" x="3000.00" y="820.00" incLanes="road22_0" intLanes="" shape="3000.00,816.80 3000.00,820.00"/>
    <junction id="end23" type="dead_end" x="3000.00" y="800.00" incLanes="road23_0" intLanes="" shape="3000.00,796.80 3000.00,800.00"/>
    <junction id="end24" type="dead_end" x="3000.00" y="780.00" incLanes="road24_0" intLanes="" shape="3000.00,776.80 3000.00,780.00"/>
    <junction id="end25" type="dead_end" x="3000.00" y="760.00" incLanes="road25_0" intLanes="" shape="3000.00,756.80 3000.00,760.00"/>
    <junction id="end26" type="dead_end" x="3000.00" y="740.00" incLanes="road26_0" intLanes="" shape="3000.00,736.80 3000.00,740.00"/>
    <junction id="end27" type="dead_end" x="3000.00" y="720.00" incLanes="road27_0" intLanes="" shape="3000.00,716.80 3000.00,720.00"/>
    <junction id="end28" type="dead_end" x="3000.00" y="700.00" incLanes="road28_0" intLanes="" shape="3000.00,696.80 3000.00,700.00"/>
    <junction id="end29" type="dead_end" x="3000.00" y="680.00" incLanes="road29_0" intLanes="" shape="3000.00,676.80 3000.00,680.00"/>
    <junction id="end3" type="dead_end" x="3000.00" y="1200.00" incLanes="road3_0" intLanes="" shape="3000.00,1196.80 3000.00,1200.00"/>
    <junction id="end30" type="dead_end" x="3000.00" y="660.00" incLanes="road30_0" intLanes="" shape="3000.00,656.80 3000.00,660.00"/>
    <junction id="end31" type="dead_end" x="3000.00" y="640.00" incLanes="road31_0" intLanes="" shape="3000.00,636.80 3000.00,640.00"/>
    <junction id="end32" type="dead_end" x="3000.00" y="620.00" incLanes="road32_0" intLanes="" shape="3000.00,616.80 3000.00,620.00"/>
    <junction id="end33" type="dead_end" x="3000.00" y="600.00" incLanes="road33_0" intLanes="" shape="3000.00,596.80 3000.00,600.00"/>
    <junction id="end34" type="dead_end" x="3000.00" y="580.00" incLanes="road34_0" intLanes="" shape="3000.00,576.80 3000.00,580.00"/>
    <junction id="end35" type="dead_end" x="3000.00" y="560.00" incLanes="road35_0" intLanes="" shape="3000.00,556.80 3000.00,560.00"/>
    <junction id="end36" type="dead_end" x="3000.00" y="540.00" incLanes="road36_0" intLanes="" shape="3000.00,536.80 3000.00,540.00"/>
    <junction id="end37" type="dead_end" x="3000.00" y="520.00" incLanes="road37_0" intLanes="" shape="3000.00,516.80 3000.00,520.00"/>
    <junction id="end38" type="dead_end" x="3000.00" y="500.00" incLanes="road38_0" intLanes="" shape="3000.00,496.80 3000.00,500.00"/>
    <junction id="end39" type="dead_end" x="3000.00" y="480.00" incLanes="road39_0" intLanes="" shape="3000.00,476.80 3000.00,480.00"/>
    <junction id="end4" type="dead_end" x="3000.00" y="1180.00" incLanes="road4_0" intLanes="" shape="3000.00,1176.80 3000.00,1180.00"/>
    <junction id="end40" type="dead_end" x="3000.00" y="460.00" incLanes="road40_0" intLanes="" shape="3000.00,456.80 3000.00,460.00"/>
    <junction id="end41" type="dead_end" x="3000.00" y="440.00" incLanes="road41_0" intLanes="" shape="3000.00,436.80 3000.00,440.00"/>
    <junction id="end42" type="dead_end" x="3000.00" y="420.00" incLanes="road42_0" intLanes="" shape="3000.00,416.80 3000.00,420.00"/>
    <junction id="end43" type="dead_end" x="3000.00" y="400.00" incLanes="road43_0" intLanes="" shape="3000.00,396.80 3000.00,400.00"/>
    <junction id="end44" type="dead_end" x="3000.00" y="380.00" incLanes="road44_0" intLanes="" shape="3000.00,376.80 3000.00,380.00"/>
    <junction id="end45" type="dead_end" x="3000.00" y="360.00" incLanes="road45_0" intLanes="" shape="3000.00,356.80 3000.00,360.00"/>
    <junction id="end46" type="dead_end" x="3000.00" y="340.00" incLanes="road46_0" intLanes="" shape="3000.00,336.80 3000.00,340.00"/>
    <junction id="end47" type="dead_end" x="3000.00" y="320.00" incLanes="road47_0" intLanes="" shape="3000.00,316.80 3000.00,320.00"/>
    <junction id="end48" type="dead_end" x="3000.00" y="300.00" incLanes="road48_0" intLanes="" shape="3000.00,296.80 3000.00,300.00"/>
    <junction id="end49" type="dead_end" x="3000.00" y="280.00" incLanes="road49_0" intLanes="" shape="3000.00,276.80 3000.00,280.00"/>
    <junction id="end5" type="dead_end" x="3000.00" y="1160.00" incLanes="road5_0" intLanes="" shape="3000.00,1156.80 3000.00,1160.00"/>
    <junction id="end50" type="dead_end" x="3000.00" y="260.00" incLanes="road50_0" intLanes="" shape="3000.00,256.80 3000.00,260.00"/>
    <junction id="end51" type="dead_end" x="3000.00" y="240.00" incLanes="road51_0" intLanes="" shape="3000.00,236.80 3000.00,240.00"/>
    <junction id="end52" type="dead_end" x="3000.00" y="220.00" incLanes="road52_0" intLanes="" shape="3000.00,216.80 3000.00,220.00"/>
    <junction id="end53" type="dead_end" x="3000.00" y="200.00" incLanes="road53_0" intLanes="" shape="3000.00,196.80 3000.00,200.00"/>
    <junction id="end54" type="dead_end" x="3000.00" y="180.00" incLanes="road54_0" intLanes="" shape="3000.00,176.80 3000.00,180.00"/>
    <junction id="end55" type="dead_end" x="3000.00" y="160.00" incLanes="road55_0" intLanes="" shape="3000.00,156.80 3000.00,160.00"/>
    <junction id="end56" type="dead_end" x="3000.00" y="140.00" incLanes="road56_0" intLanes="" shape="3000.00,136.80 3000.00,140.00"/>
    <junction id="end57" type="dead_end" x="3000.00" y="120.00" incLanes="road57_0" intLanes="" shape="3000.00,116.80 3000.00,120.00"/>
    <junction id="end58" type="dead_end" x="3000.00" y="100.00" incLanes="road58_0" intLanes="" shape="3000.00,96.80 3000.00,100.00"/>
    <junction id="end59" type="dead_end" x="3000.00" y="80.00" incLanes="road59_0" intLanes="" shape="3000.00,76.80 3000.00,80.00"/>
    <junction id="end6" type="dead_end" x="3000.00" y="1140.00" incLanes="road6_0" intLanes="" shape="3000.00,1136.80 3000.00,1140.00"/>
    <junction id="end60" type="dead_end" x="3000.00" y="60.00" incLanes="road60_0" intLanes="" shape="3000.00,56.80 3000.00,60.00"/>
    <junction id="end61" type="dead_end" x="3000.00" y="40.00" incLanes="road61_0" intLanes="" shape="3000.00,36.80 3000.00,40.00"/>
    <junction id="end62" type="dead_end" x="3000.00" y="20.00" incLanes="road62_0" intLanes="" shape="3000.00,16.80 3000.00,20.00"/>
    <junction id="end63" type="dead_end" x="3000.00" y="0.00" incLanes="road63_0" intLanes="" shape="3000.00,-3.20 3000.00,0.00"/>
    <junction id="end7" type="dead_end" x="3000.00" y="1120.00" incLanes="road7_0" intLanes="" shape="3000.00,1116.80 3000.00,1120.00"/>
    <junction id="end8" type="dead_end" x="3000.00" y="1100.00" incLanes="road8_0" intLanes="" shape="3000.00,1096.80 3000.00,1100.00"/>
    <junction id="end9" type="dead_end" x="3000.00" y="1080.00" incLanes="road9_0" intLanes="" shape="3000.00,1076.80 3000.00,1080.00"/>
    <junction id="start0" type="dead_end" x="0.00" y="1260.00" incLanes="" intLanes="" shape="0.00,1260.00 0.00,1256.80"/>
    <junction id="start1" type="dead_end" x="0.00" y="1240.00" incLanes="" intLanes="" shape="0.00,1240.00 0.00,1236.80"/>
    <junction id="start10" type="dead_end" x="0.00" y="1060.00" incLanes="" intLanes="" shape="0.00,1060.00 0.00,1056.80"/>
    <junction id="start11" type="dead_end" x="0.00" y="1040.00" incLanes="" intLanes="" shape="0.00,1040.00 0.00,1036.80"/>
    <junction id="start12" type="dead_end" x="0.00" y="1020.00" incLanes="" intLanes="" shape="0.00,1020.00 0.00,1016.80"/>
    <junction id="start13" type="dead_end" x="0.00" y="1000.00" incLanes="" intLanes="" shape="0.00,1000.00 0.00,996.80"/>
    <junction id="start14" type="dead_end" x="0.00" y="980.00" incLanes="" intLanes="" shape="0.00,980.00 0.00,976.80"/>
    <junction id="start15" type="dead_end" x="0.00" y="960.00" incLanes="" intLanes="" shape="0.00,960.00 0.00,956.80"/>
    <junction id="start16" type="dead_end" x="0.00" y="940.00" incLanes="" intLanes="" shape="0.00,940.00 0.00,936.80"/>
    <junction id="start17" type="dead_end" x="0.00" y="920.00" incLanes="" intLanes="" shape="0.00,920.00 0.00,916.80"/>
    <junction id="start18" type="dead_end" x="0.00" y="900.00" incLanes="" intLanes="" shape="0.00,900.00 0.00,896.80"/>
    <junction id="start19" type="dead_end" x="0.00" y="880.00" incLanes="" intLanes="" shape="0.00,880.00 0.00,876.80"/>
    <junction id="start2" type="dead_end" x="0.00" y="1220.00" incLanes="" intLanes="" shape="0.00,1220.00 0.00,1216.80"/>
    <junction id="start20" type="dead_end" x="0.00" y="860.00" incLanes="" intLanes="" shape="0.00,860.00 0.00,856.80"/>
    <junction id="start21" type="dead_end" x="0.00" y="840.00" incLanes="" intLanes="" shape="0.00,840.00 0.00,836.80"/>
    <junction id="start22" type="dead_end" x="0.00" y="820.00" incLanes="" intLanes="" shape="0.00,820.00 0.00,816.80"/>
    <junction id="start23" type="dead_end" x="0.00" y="800.00" incLanes="" intLanes="" shape="0.00,800.00 0.00,796.80"/>
    <junction id="start24" type="dead_end" x="0.00" y="780.00" incLanes="" intLanes="" shape="0.00,780.00 0.00,776.80"/>
    <junction id="start25" type="dead_end" x="0.00" y="760.00" incLanes="" intLanes="" shape="0.00,760.00 0.00,756.80"/>
    <junction id="start26" type="dead_end" x="0.00" y="740.00" incLanes="" intLanes="" shape="0.00,740.00 0.00,736.80"/>
    <junction id="start27" type="dead_end" x="0.00" y="720.00" incLanes="" intLanes="" shape="0.00,720.00 0.00,716.80"/>
    <junction id="start28" type="dead_end" x="0.00" y="700.00" incLanes="" intLanes="" shape="0.00,700.00 0.00,696.80"/>
    <junction id="start29" type="dead_end" x="0.00" y="680.00" incLanes="" intLanes="" shape="0.00,680.00 0.00,676.80"/>
    <junction id="start3" type="dead_end" x="0.00" y="1200.00" incLanes="" intLanes="" shape="0.00,1200.00 0.00,1196.80"/>
    <junction id="start30" type="dead_end" x="0.00" y="660.00" incLanes="" intLanes="" shape="0.00,660.00 0.00,656.80"/>
    <junction id="start31" type="dead_end" x="0.00" y="640.00" incLanes="" intLanes="" shape="0.00,640.00 0.00,636.80"/>
    <junction id="start32" type="dead_end" x="0.00" y="620.00" incLanes="" intLanes="" shape="0.00,620.00 0.00,616.80"/>
    <junction id="start33" type="dead_end" x="0.00" y="600.00" incLanes="" intLanes="" shape="0.00,600.00 0.00,596.80"/>
    <junction id="start34" type="dead_end" x="0.00" y="580.00" incLanes="" intLanes="" shape="0.00,580.00 0.00,576.80"/>
    <junction id="start35" type="dead_end" x="0.00" y="560.00" incLanes="" intLanes="" shape="0.00,560.00 0.00,556.80"/>
    <junction id="start36" type="dead_end" x="0.00" y="540.00" incLanes="" intLanes="" shape="0.00,540.00 0.00,536.80"/>
    <junction id="start37" type="dead_end" x="0.00" y="520.00" incLanes="" intLanes="" shape="0.00,520.00 0.00,516.80"/>
    <junction id="start38" type="dead_end" x="0.00" y="500.00" incLanes="" intLanes="" shape="0.00,500.00 0.00,496.80"/>
    <junction id="start39" type="dead_end" x="0.00" y="480.00" incLanes="" intLanes="" shape="0.00,480.00 0.00,476.80"/>
    <junction id="start4" type="dead_end" x="0.00" y="1180.00" incLanes="" intLanes="" shape="0.00,1180.00 0.00,1176.80"/>
    <junction id="start40" type="dead_end" x="0.00" y="460.00" incLanes="" intLanes="" shape="0.00,460.00 0.00,456.80"/>
    <junction id="start41" type="dead_end" x="0.00" y="440.00" incLanes="" intLanes="" shape="0.00,440.00 0.00,436.80"/>
    <junction id="start42" type="dead_end" x="0.00" y="420.00" incLanes="" intLanes="" shape="0.00,420.00 0.00,416.80"/>
    <junction id="start43" type="dead_end" x="0.00" y="400.00" incLanes="" intLanes="" shape="0.00,400.00 0.00,396.80"/>
    <junction id="start44" type="dead_end" x="0.00" y="380.00" incLanes="" intLanes="" shape="0.00,380.00 0.00,376.80"/>
    <junction id="start45" type="dead_end" x="0.00" y="360.00" incLanes="" intLanes="" shape="0.00,360.00 0.00,356.80"/>
    <junction id="start46" type="dead_end" x="0.00" y="340.00" incLanes="" intLanes="" shape="0.00,340.00 0.00,336.80"/>
    <junction id="start47" type="dead_end" x="0.00" y="320.00" incLanes="" intLanes="" shape="0.00,320.00 0.00,316.80"/>
    <junction id="start48" type="dead_end" x="0.00" y="300.00" incLanes="" intLanes="" shape="0.00,300.00 0.00,296.80"/>
    <junction id="start49" type="dead_end" x="0.00" y="280.00" incLanes="" intLanes="" shape="0.00,280.00 0.00,276.80"/>
    <junction id="start5" type="dead_end" x="0.00" y="1160.00" incLanes="" intLanes="" shape="0.00,1160.00 0.00,1156.80"/>
    <junction id="start50" type="dead_end" x="0.00" y="260.00" incLanes="" intLanes="" shape="0.00,260.00 0.00,256.80"/>
    <junction id="start51" type="dead_end" x="0.00" y="240.00" incLanes="" intLanes="" shape="0.00,240.00 0.00,236.80"/>
    <junction id="start52" type="dead_end" x="0.00" y="220.00" incLanes="" intLanes="" shape="0.00,220.00 0.00,216.80"/>
    <junction id="start53" type="dead_end" x="0.00" y="200.00" incLanes="" intLanes="" shape="0.00,200.00 0.00,196.80"/>
    <junction id="start54" type="dead_end" x="0.00" y="180.00" incLanes="" intLanes="" shape="0.00,180.00 0.00,176.80"/>
    <junction id="start55" type="dead_end" x="0.00" y="160.00" incLanes="" intLanes="" shape="0.00,160.00 0.00,156.80"/>
    <junction id="start56" type="dead_end" x="0.00" y="140.00" incLanes="" intLanes="" shape="0.00,140.00 0.00,136.80"/>
    <junction id="start57" type="dead_end" x="0.00" y="120.00" incLanes="" intLanes="" shape="0.00,120.00 0.00,116.80"/>
    <junction id="start58" type="dead_end" x="0.00" y="100.00" incLanes="" intLanes="" shape="0.00,100.00 0.00,96.80"/>
    <junction id="start59" type="dead_end" x="0.00" y="80.00" incLanes="" intLanes="" shape="0.00,80.00 0.00,76.80"/>
    <junction id="start6" type="dead_end" x="0.00" y="1140.00" incLanes="" intLanes="" shape="0.00,1140.00 0.00,1136.80"/>
    <junction id="start60" type="dead_end" x="0.00" y="60.00" incLanes="" intLanes="" shape="0.00,60.00 0.00,56.80"/>
    <junction id="start61" type="dead_end" x="0.00" y="40.00" incLanes="" intLanes="" shape="0.00,40.00 0.00,36.80"/>
    <junction id="start62" type="dead_end" x="0.00" y="20.00" incLanes="" intLanes="" shape="0.00,20.00 0.00,16.80"/>
    <junction id="start63" type="dead_end" x="0.00" y="0.00" incLanes="" intLanes="" shape="0.00,0.00 0.00,-3.20"/>
    <junction id="start7" type="dead_end" x="0.00" y="1120.00" incLanes="" intLanes="" shape="0.00,1120.00 0.00,1116.80"/>
    <junction id="start8" type="dead_end" x="0.00" y="1100.00" incLanes="" intLanes="" shape="0.00,1100.00 0.00,1096.80"/>
    <junction id="start9" type="dead_end" x="0.00" y="1080.00" incLanes="" intLanes="" shape="0.00,1080.00 0.00,1076.80"/>

</net>
